"""MkDocs hook: the report's figures (reports/figures/*.png, made by the `report` stage) join the
site under the same path, so a page shows one as ``![...](reports/figures/NAME.png)`` without a
copy under docs/."""

from pathlib import Path

from mkdocs.structure.files import File

FIGURES = Path("reports/figures")


def on_files(files, config):
    root = Path(config["config_file_path"]).parent
    for png in sorted((root / FIGURES).glob("*.png")):
        files.append(File(str(png.relative_to(root)), str(root), config["site_dir"], False))
    return files

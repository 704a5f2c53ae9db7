"""Section "Data and graphs": the dataset counted against the paper's table, the tactile graph,
and two grasps drawn as graphs."""

from __future__ import annotations

from tactilegcn.config.views import data_config, graph_config
from tactilegcn.data.graphs import edge_index_for
from tactilegcn.data.schema import read_grasps
from tactilegcn.data.sensor import taxel_coordinates_in
from tactilegcn.report import paper
from tactilegcn.report.figures_graphs import (
    plot_sample_graphs,
    plot_tactile_graph_3d,
    shared_value_range,
)
from tactilegcn.report.inputs import ReportInputs
from tactilegcn.report.section import Claim, Section, heading
from tactilegcn.report.tables import taxel_table, to_markdown, write_table

TITLE = "Data and graphs"
SAMPLE_KS = (0, 2, 4, 8)
SAMPLES = ((0, "stable"), (1, "slip"))


def render(inp: ReportInputs) -> Section:
    data, graph = data_config(inp.params), graph_config(inp.params)
    write_table(inp.dataset, inp.tables / "dataset", index=True)
    write_table(taxel_table(), inp.tables / "taxel_coordinates", digits=9)
    coords = taxel_coordinates_in()
    edges = {k: edge_index_for(k, graph.manual_symmetric, graph.knn_axes) for k in SAMPLE_KS}
    plot_tactile_graph_3d(coords, edges[0], inp.figures / "tactile_graph_3d.png")
    first = data.files_of("train")[0]
    grasps = read_grasps(data.raw_dir / first.name)
    rows = {name: int((grasps.labels == label).nonzero()[0][0]) for label, name in SAMPLES}
    scale = shared_value_range(*(grasps.readings[n] for n in rows.values()))
    for name, n in rows.items():
        plot_sample_graphs(
            grasps.readings[n],
            coords,
            edges,
            inp.figures / f"sample_graphs_{name}.png",
            title=f"{first.orientation}, row {n + 1}: {grasps.objects[n]} ({name})",
            value_range=scale,
        )
    same = not inp.dataset_mismatches
    lines = [
        *heading(TITLE),
        "biotacsp-stability-set-v2: three BioTac SP sensors (index, middle, thumb; 24 "
        "electrodes each) on a Shadow hand, one reading per grasp, labelled stable or slip. "
        "Three training files and three test files, one per hand orientation (palm down, "
        "palm 45°, palm side); each file is one recording session. The test files hold 10 "
        "objects never seen in training, each grasped in all three orientations. Counted from "
        "the downloaded CSVs: "
        + (
            "identical to the paper's table."
            if same
            else "**differs from the paper's table:** " + "; ".join(inp.dataset_mismatches)
        ),
        "",
        to_markdown(inp.dataset, index=True),
        "A grasp is a graph of 24 nodes (the electrodes, at their positions on the sensor) with "
        "3 features per node (that electrode's reading on the index, middle and thumb sensor). "
        "k = 0 is the authors' hand-made edge list; k ≥ 1 links each electrode to its k nearest "
        "in the sensor's X-Z plane.",
        "",
        "![tactile graph](figures/tactile_graph_3d.png)",
        "",
        f"Two training grasps (the first stable and the first slip of the {first.orientation} "
        "file) on the graphs k = 0, 2, 4, 8. Fill: the raw reading interpolated between electrodes "
        "(linear over a triangulation of their positions, for the eye only; the network sees "
        "the 24 values). Circle area: the electrode's |reading − median of its finger's 24|, "
        "on one scale for both grasps.",
        "",
        "![stable grasp](figures/sample_graphs_stable.png)",
        "",
        "![slipping grasp](figures/sample_graphs_slip.png)",
        "",
    ]
    total, ref = inp.dataset.loc["total"], paper.DATASET["total"]
    claim = Claim(
        claim="dataset: grasps per split and label",
        paper=f"train {ref.train_stable} / {ref.train_slip}, test {ref.test_stable} / "
        f"{ref.test_slip} (stable / slip)",
        ours=f"train {total['train_stable']} / {total['train_slip']}, test "
        f"{total['test_stable']} / {total['test_slip']}",
        protocol="counted from the downloaded CSVs",
        verdict="identical" if same else "differs",
        test="exact counts, every cell of the paper's table",
        section=TITLE,
    )
    appendix = [
        "### Taxel coordinates",
        "",
        "Inches, the paper's table: [tables/taxel_coordinates.md](tables/taxel_coordinates.md).",
        "",
    ]
    return Section(
        TITLE, lines, claims=[claim], appendix=appendix, metrics={"dataset_matches_paper": same}
    )

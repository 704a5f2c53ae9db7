"""The report's sections, one module each, in the order the report shows them.

Each module has ``TITLE`` and ``render(inputs) -> Section``; the summary (rendered last, shown
first) reads the others' claims and findings. :mod:`tactilegcn.report.build` loops over these
lists.
"""

from tactilegcn.report.sections import (
    champion,
    connectivity,
    data,
    depth,
    differences,
    epoch_selection,
    families,
    glossary,
    models,
    new_session,
    protocol,
    recipe,
    session,
    summary,
    test_table,
    test_use,
    validation,
)

#: "Reproduction": what the paper did, as it did it, and where we differ
REPRODUCTION = (data, depth, connectivity, protocol, test_table, epoch_selection, differences)
#: "Beyond the paper": what a referee would ask next
BEYOND = (validation, session, new_session, models, champion, families, test_use)
#: sections with appendix parts only
APPENDIX = (recipe, glossary)

__all__ = ["APPENDIX", "BEYOND", "REPRODUCTION", "summary"]

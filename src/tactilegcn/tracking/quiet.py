"""MLflow's known warnings at a restore, silenced by category, message and origin; none other.

``tactilegcn restore-runs`` re-logs the champion as a pyfunc model and reads runs through
MLflow's SQL store, and MLflow 3.18 warns each time about choices this project made on purpose:

- ``UserWarning`` "An input example was not provided ...": the model's signature is given
  explicitly (:func:`tactilegcn.tracking.serving.signature`: the 72 columns, the outputs and
  the calibration params), which is what an input example would let MLflow infer;
- the ``mlflow.pyfunc`` logger's "Passing a Python object as `python_model` causes it to be
  serialized using CloudPickle ...": the object is the project's own model class, and the
  pickle is re-read only from the project's own archives and store;
- ``DeprecationWarning`` (SQLAlchemy's) "The ``noload`` loader strategy is deprecated", raised
  where MLflow's SQL store sets up its mappers (hidden by Python's default filters; shown by
  pytest and ``-W default``).

MLflow's UserWarning "Add type hints to the `predict` method ..." is raised under its own
``simplefilter("once")``, which outranks any filter set around it; the model's ``predict``
carries the ``pd.DataFrame`` hint instead (MLflow takes it as "no validation, no inferred
signature", as before), so that warning is never raised.

Each is matched by its category, the start of its message and MLflow as its origin (a warning
raised from MLflow's modules, a record of the named logger), inside
:func:`known_mlflow_warnings_silenced` only: any other warning, also one with the same text from
elsewhere, passes through.
"""

from __future__ import annotations

import contextlib
import logging
import re
import warnings
from collections.abc import Iterator

_ANSI = r"(?:\x1b\[[\d;]*m)?"  # MLflow colours some of its warnings
KNOWN_WARNINGS: tuple[tuple[type[Warning], str], ...] = (
    (UserWarning, _ANSI + r"An input example was not provided when logging the model"),
    (DeprecationWarning, r"The ``noload`` loader strategy is deprecated"),
)
MLFLOW_MODULES = r"mlflow(?:\.|$)"  # where a known warning comes from
KNOWN_LOG_RECORDS: tuple[tuple[str, str], ...] = (
    ("mlflow.pyfunc", r"Passing a Python object as `python_model` causes it to be serialized"),
)


class _DropMatching(logging.Filter):
    def __init__(self, pattern: str) -> None:
        super().__init__()
        self.pattern = re.compile(pattern)

    def filter(self, record: logging.LogRecord) -> bool:
        return not (record.levelno == logging.WARNING and self.pattern.match(record.getMessage()))


@contextlib.contextmanager
def known_mlflow_warnings_silenced() -> Iterator[None]:
    """Within the block, drop exactly :data:`KNOWN_WARNINGS` (raised from MLflow's modules) and
    :data:`KNOWN_LOG_RECORDS`; the filters in force before come back after it."""
    added = [(logging.getLogger(name), _DropMatching(p)) for name, p in KNOWN_LOG_RECORDS]
    with warnings.catch_warnings():
        for category, message in KNOWN_WARNINGS:
            warnings.filterwarnings("ignore", message, category, MLFLOW_MODULES)
        for logger, drop in added:
            logger.addFilter(drop)
        try:
            yield
        finally:
            for logger, drop in added:
                logger.removeFilter(drop)

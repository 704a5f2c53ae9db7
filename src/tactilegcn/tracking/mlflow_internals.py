"""The one door to MLflow's internals: what the public ``MlflowClient`` cannot do, in one place.

Every other module talks to MLflow through the public client, its entities and its exceptions.
What is used here, and why the public API cannot do it:

- ``mlflow.store.tracking.sqlalchemy_store.SqlAlchemyStore``, its ``ManagedSessionMaker`` and
  the ORM row ``mlflow.store.tracking.dbmodels.models.SqlRun`` (with
  ``mlflow.utils.uri.append_to_uri_path`` for the artifact URI MLflow itself gives a run):
  restoring an archived run needs its **archived run id**, and ``MlflowClient.create_run``
  always draws a new one. Only a SQL store can take a chosen id, as a row inserted by hand.
- ``SqlAlchemyStore._hard_delete_run``: a half-restored run must go entirely, so that a later
  restore does not take it as present. ``MlflowClient.delete_run`` only marks it deleted (the row
  and its id stay); ``mlflow gc`` does the same deletion, but as a command, for deleted runs only.
- ``mlflow.store.artifact.artifact_repository_registry.get_artifact_repository``: the client
  caches artifact repositories by run id, so in a process that used two stores holding the same
  run id (export from one, restore into another) ``MlflowClient.log_artifacts`` would send the
  files to the other store's run. A repository made from the run's own artifact URI cannot.
- ``sqlalchemy.exc.IntegrityError`` in an error's cause chain: the one signal that a write lost
  a race on a unique row, whatever the database (SQLite, PostgreSQL, MySQL). MLflow's session
  maker re-raises it as ``MlflowException(BAD_REQUEST)`` *from* it, a code far too broad to
  retry on. Through an ``mlflow server`` the class does not travel, only the message; that keeps
  SQLAlchemy's own code of the class (the ``sqlalche.me/e/<version>/gkpj`` link it appends to
  every IntegrityError), which is what is matched there, never the database's wording (SQLite's
  "UNIQUE constraint failed" is PostgreSQL's "duplicate key value violates unique constraint").

Checked against MLflow 3.18.0 (requirements.lock) and SQLAlchemy 2.1; pyproject allows
``mlflow>=3.0,<4``. ``tests/test_mlflow_internals.py`` exercises each use on SQLite, through an
``mlflow server`` and, where PostgreSQL is installed, on a throw-away PostgreSQL cluster: on
another MLflow version, that file says whether this module still holds.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping
from typing import Any

SERVER_SCHEMES = ("http:", "https:", "databricks", "file:")


class NotASqlStore(ValueError):
    """A tracking URI that is no SQL database (a server, Databricks, a file store)."""


def is_sql_store(uri: str) -> bool:
    """Whether ``uri`` names a database MLflow reaches through SQLAlchemy (``sqlite:///…`` etc.)."""
    return not uri.startswith(SERVER_SCHEMES) and "://" in uri


def sql_store(uri: str, artifact_root: str) -> Any:
    """MLflow's SQLAlchemy tracking store on ``uri`` (:class:`NotASqlStore` if it is none)."""
    if not is_sql_store(uri):
        raise NotASqlStore(uri)
    from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore  # lazy: internals only

    return SqlAlchemyStore(uri, artifact_root)


def insert_run(store: Any, experiment_id: str, artifact_location: str, run: Mapping) -> None:
    """The row of an archived run with its id, name, user and start time (one transaction).

    It is RUNNING with no end time: the caller logs the rest through the public client, then
    sets the archived status and end time with ``set_terminated``.
    """
    from mlflow.entities import LifecycleStage, SourceType  # lazy: internals only
    from mlflow.store.tracking.dbmodels.models import SqlRun
    from mlflow.utils.uri import append_to_uri_path

    with store.ManagedSessionMaker(read_only=False) as session:
        session.add(
            SqlRun(
                name=run.get("run_name") or run["run_id"],
                artifact_uri=append_to_uri_path(artifact_location, run["run_id"], "artifacts"),
                run_uuid=run["run_id"],
                experiment_id=int(experiment_id),
                source_type=SourceType.to_string(SourceType.UNKNOWN),
                source_name="",
                entry_point_name="",
                user_id=run.get("user_id") or "",
                status="RUNNING",
                start_time=run.get("start_time"),
                end_time=None,
                deleted_time=None,
                source_version="",
                lifecycle_stage=LifecycleStage.ACTIVE,
            )
        )


def hard_delete_run(store: Any, run_id: str) -> None:
    """The run's row and everything logged to it, gone (as ``mlflow gc`` deletes)."""
    store._hard_delete_run(run_id)


def log_artifacts_at(artifact_uri: str, local_dir: str) -> None:
    """Upload ``local_dir`` to ``artifact_uri`` (a run's ``info.artifact_uri``), bypassing the
    client's per-run-id cache of repositories."""
    from mlflow.store.artifact.artifact_repository_registry import (  # lazy: internals only
        get_artifact_repository,
    )

    get_artifact_repository(artifact_uri).log_artifacts(local_dir)


def _chain(exc: BaseException) -> Iterator[BaseException]:
    """``exc`` and its causes and contexts, each once."""
    seen: set[int] = set()
    todo = [exc]
    while todo:
        err = todo.pop()
        if err is None or id(err) in seen:
            continue
        seen.add(id(err))
        yield err
        todo.extend([err.__cause__, err.__context__])


def is_write_conflict(exc: BaseException) -> bool:
    """Whether ``exc`` is a write that lost a race on a unique row (see the module's docstring):
    a SQLAlchemy ``IntegrityError`` among its causes, or, from an ``mlflow server``, SQLAlchemy's
    code for that class in the message."""
    from sqlalchemy.exc import IntegrityError  # lazy: MLflow's dependency, only on an error

    if any(isinstance(err, IntegrityError) for err in _chain(exc)):
        return True
    from mlflow.exceptions import RestException  # lazy: as above

    link = rf"sqlalche\.me/e/[\w.]+/{re.escape(IntegrityError.code)}\b"
    return isinstance(exc, RestException) and re.search(link, str(exc)) is not None

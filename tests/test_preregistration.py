"""Pre-registration: the commit since which params.yaml holds the spec a scoring ran with."""

from __future__ import annotations

import subprocess

import yaml

from tactilegcn.evaluation.preregistration import preregistration, spec_digest, spec_of


def git(repo, *args):
    env = {"GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t", "GIT_COMMITTER_NAME": "t",
           "GIT_COMMITTER_EMAIL": "t@t", "PATH": "/usr/bin:/bin"}  # fmt: skip
    out = subprocess.run(["git", *args], cwd=repo, env=env, capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def commit_params(repo, gen, message, other="x"):
    params = {"pipeline": {"generalization": gen, "other": other}}
    (repo / "params.yaml").write_text(yaml.safe_dump(params))
    git(repo, "add", "params.yaml")
    git(repo, "commit", "-q", "-m", message)
    return git(repo, "rev-parse", "HEAD")


def test_the_oldest_commit_of_the_current_spec_is_its_registration(tmp_path):
    git(tmp_path, "init", "-q")
    old = {"candidates": {"k": [0]}, "champion": {"tie_margin": 0.005}, "seeds": 5}
    new = {"candidates": {"k": [0, 1]}, "champion": {"tie_margin": 0.005}, "seeds": 5}
    commit_params(tmp_path, old, "old spec")
    registered = commit_params(tmp_path, new, "new spec")
    commit_params(tmp_path, {**new, "seeds": 3}, "seeds are not part of the spec")
    commit_params(tmp_path, {**new, "seeds": 3}, "another file in params", other="y")
    record = preregistration(new, tmp_path)
    assert record["commit"] == registered and record["digest"] == spec_digest(spec_of(new))
    assert record["keys"] == ["candidates", "selection_rounds", "calibration_study", "champion"]
    # the old spec was registered at the first commit, but the history moved on: it is not
    # the committed one any more
    assert preregistration(old, tmp_path)["commit"] is None
    # an uncommitted edit of the spec: never registered
    edited = {**new, "champion": {"tie_margin": 0.01}}
    assert preregistration(edited, tmp_path)["commit"] is None


def test_without_git_history_nothing_is_registered(tmp_path):
    record = preregistration({"candidates": {}}, tmp_path)
    assert record["commit"] is None and record["date"] is None and len(record["digest"]) == 16

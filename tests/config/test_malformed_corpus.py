"""The malformed-scenario corpus: each file under ``tests/config/malformed`` is wrong one way.

``cosim run FILE`` must refuse each with exit code 2 and one ``error: <field>: <problem>``
line on stderr (no traceback), before it writes any file (an empty ``--out`` may be left).
The first line of every file is ``# expect: <text>``: the dotted field the error line must
name (``error: <field>: ...``) or, for file-level mistakes, a piece of the problem text.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from cosim.cli import main

CORPUS = Path(__file__).parent / "malformed"
FILES = sorted(CORPUS.glob("*.yaml"))
REPO = Path(__file__).resolve().parents[2]

NO_HEADER = {"file_empty.yaml": "the file is empty"}
"""Files that cannot hold the ``# expect:`` line (it would make them something else)."""

_FIELD = re.compile(r"[A-Za-z_][\w.\[\]]*")
SECTIONS = ("file", "top", "network", "traffic", "task", "learner", "train", "sweep")


def expected(path: Path) -> str:
    if path.name in NO_HEADER:
        return NO_HEADER[path.name]
    first = path.read_bytes().split(b"\n", 1)[0].decode("ascii")
    assert first.startswith("# expect: "), f"{path.name}: no '# expect:' first line"
    return first.removeprefix("# expect: ").strip()


def check_refused(rc: int, err: str, out: Path, want: str) -> None:
    """Exit code 2, at most 3 lines naming ``want``, no traceback, no file under ``out``."""
    assert rc == 2, err
    assert "Traceback" not in err, err
    lines = err.splitlines()
    assert 1 <= len(lines) <= 3, err
    error = [line for line in lines if line.startswith("error: ")]
    assert len(error) == 1 and len(error[0]) < 1200, err
    if _FIELD.fullmatch(want):  # a field: the line names it as the culprit
        assert error[0].startswith(f"error: {want}: "), err
    else:
        assert want in error[0], err
    assert not out.exists() or not any(out.rglob("*")), sorted(out.rglob("*"))


def _param(path: Path) -> object:
    return pytest.param(path, id=path.stem)


def test_corpus_is_broad() -> None:
    assert len(FILES) >= 60
    for section in SECTIONS:
        assert sum(p.name.startswith(section + "_") for p in FILES) >= 4, section
    assert all(p.name.split("_")[0] in SECTIONS for p in FILES)
    for p in FILES:
        expected(p)
    assert set(NO_HEADER) <= {p.name for p in FILES}


@pytest.mark.parametrize("path", [_param(p) for p in FILES])
def test_run_refuses_in_one_line(
    path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    rc = main(["run", str(path), "--out", str(out), "--quiet"])
    captured = capsys.readouterr()
    check_refused(rc, captured.err, out, expected(path))
    assert captured.out == ""


VALIDATE = [
    "file_duplicate_section.yaml",
    "file_deep_nesting.yaml",
    "top_non_string_keys.yaml",
    "network_channel_kind_mapping.yaml",
    "traffic_nothing_to_send.yaml",
    "learner_exploration_ou_diverges.yaml",
    "sweep_configs_set_also_grid.yaml",
]


@pytest.mark.parametrize("name", VALIDATE)
def test_validate_refuses_the_same_way(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = main(["validate", str(CORPUS / name)])
    captured = capsys.readouterr()
    check_refused(rc, captured.err, tmp_path / "out", expected(CORPUS / name))
    assert captured.out == ""


OUT_OF_PROCESS = [
    ("run", "file_not_utf8_latin1.yaml"),
    ("run", "file_duplicate_field.yaml"),
    ("run", "network_channel_kind_list.yaml"),
    ("run", "traffic_policy_params_overflow_int64.yaml"),
    ("run", "sweep_grid_varies_seed.yaml"),
    ("validate", "top_non_string_keys.yaml"),
    ("validate", "network_topology_geometric_seed_negative.yaml"),
]


def test_console_script_refuses_the_same_way(tmp_path: Path) -> None:
    """The real ``python -m cosim``: exit code and stderr as in-process (all at once)."""
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
    }
    procs = []
    for k, (command, name) in enumerate(OUT_OF_PROCESS):
        cwd = tmp_path / f"cwd{k}"
        cwd.mkdir()
        args = [sys.executable, "-m", "cosim", command, str(CORPUS / name)]
        if command == "run":
            args += ["--out", str(cwd / "out"), "--quiet"]
        proc = subprocess.Popen(
            args, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        procs.append((proc, cwd, name))
    for proc, cwd, name in procs:
        stdout, stderr = proc.communicate(timeout=60)
        check_refused(proc.returncode, stderr, cwd / "out", expected(CORPUS / name))
        assert stdout == "" and not [p for p in cwd.rglob("*") if not p.is_dir()], name

"""rhc_toolbox.files: atomic writes with the umask's modes, staged folders, and the
writability check made before any work."""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.files import atomic_write, atomic_write_csv, check_writable, staged_directory
from tests.helpers import shared_tmp_dir, unprivileged_env, unprivileged_prefix


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


@pytest.fixture(params=[0o022, 0o077, 0o002])
def umask(request: pytest.FixtureRequest) -> Iterator[int]:
    old = os.umask(request.param)
    try:
        yield request.param
    finally:
        os.umask(old)


def test_atomic_write_follows_the_umask(tmp_path: Path, umask: int) -> None:
    path = tmp_path / "a.txt"
    atomic_write(path, lambda f: f.write(b"x"))
    atomic_write_csv(tmp_path / "t.csv", [{"a": 1}], ["a"])
    assert path.read_bytes() == b"x"
    assert _mode(path) == _mode(tmp_path / "t.csv") == 0o666 & ~umask
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "t.csv"]


def test_atomic_write_replaces_and_keeps_the_old_file_on_failure(tmp_path: Path) -> None:
    path = tmp_path / "a.txt"
    atomic_write(path, lambda f: f.write(b"old"))
    atomic_write(path, lambda f: f.write(b"new"))

    def broken(handle: object) -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        atomic_write(path, broken)
    assert path.read_bytes() == b"new" and [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_staged_directory_follows_the_umask(tmp_path: Path, umask: int) -> None:
    target = tmp_path / "new" / "out"
    with staged_directory(target) as staging:
        atomic_write(staging / "a.json", lambda f: f.write(b"{}"))
        (staging / "b.txt").write_text("b", encoding="utf-8")
    assert _mode(target) == _mode(target.parent) == 0o777 & ~umask
    assert _mode(target / "a.json") == _mode(target / "b.txt") == 0o666 & ~umask
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["a.json", "b.txt", "new", "out"]


def test_writable_folders_pass_and_nothing_is_left(tmp_path: Path) -> None:
    assert check_writable(tmp_path, "--out") == tmp_path
    assert check_writable(tmp_path / "a" / "b", "--out", staged=True) == tmp_path / "a" / "b"
    (tmp_path / "c").mkdir()
    check_writable(tmp_path / "c", "--out", files=("x.json",), folders=("runs",), staged=True)
    assert [p.name for p in tmp_path.iterdir()] == ["c"] and not list((tmp_path / "c").iterdir())


def test_a_relative_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    check_writable(Path("runs") / "x", "--out", staged=True)
    check_writable("", "--out", staged=True)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("make", "out", "why"),
    [
        ("file", "f", "it is a file"),
        ("file", "f/sub/deeper", "'{root}/f' is a file"),
        ("link", "dangling", "it is not a folder"),
        ("link", "dangling/sub", "'{root}/dangling' is not a folder"),
        ("folder", "d", "'{root}/d/summary.json' is a folder, not a file"),
        ("runs-file", "r", "'{root}/r/runs' is not a folder"),
    ],
)
def test_unwritable_folders(tmp_path: Path, make: str, out: str, why: str) -> None:
    if make == "file":
        (tmp_path / "f").write_text("", encoding="utf-8")
    elif make == "link":
        (tmp_path / "dangling").symlink_to(tmp_path / "nowhere")
    elif make == "folder":
        (tmp_path / "d" / "summary.json").mkdir(parents=True)
    else:
        (tmp_path / "r").mkdir()
        (tmp_path / "r" / "runs").write_text("", encoding="utf-8")
    before = sorted(tmp_path.rglob("*"))
    with pytest.raises(ScenarioError) as caught:
        check_writable(tmp_path / out, "--out", files=("summary.json",), folders=("runs",))
    assert caught.value.field == "--out"
    expected = why.format(root=tmp_path)
    assert caught.value.message == (
        f"must be a folder that can be created and written (got {str(tmp_path / out)!r}: "
        f"{expected})"
    )
    assert sorted(tmp_path.rglob("*")) == before


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs Linux's /proc")
def test_below_proc() -> None:
    with pytest.raises(ScenarioError, match=r"cannot create files in /proc: "):
        check_writable("/proc/rhc-toolbox-out", "--out")


READ_ONLY_CHECKS = """
import sys
from pathlib import Path
from rhc_toolbox.errors import ScenarioError
from rhc_toolbox.files import check_writable
locked = Path(sys.argv[1])
for target, staged in ((locked / "new", False), (locked / "out", False), (locked / "out", True)):
    try:
        check_writable(target, "--out", staged=staged)
        print("ok")
    except ScenarioError as error:
        print(error)
"""


def test_read_only_folders() -> None:
    """As an unprivileged user (root, who ignores permission bits, runs the checks as
    nobody through setpriv)."""
    prefix, why_not = unprivileged_prefix()
    if prefix is None:
        pytest.skip(f"needs an unprivileged user: {why_not}")
    folder = shared_tmp_dir()
    locked = folder / "locked"
    (locked / "out").mkdir(parents=True)
    (locked / "out").chmod(0o777)
    locked.chmod(0o555)
    try:
        proc = subprocess.run(
            [*prefix, sys.executable, "-c", READ_ONLY_CHECKS, str(locked)],
            capture_output=True,
            text=True,
            check=True,
            env=unprivileged_env(folder),
        )
        new, itself, beside = proc.stdout.splitlines()
        assert "Permission denied" in new
        assert itself == "ok"  # the folder itself is writable...
        assert f"cannot create files in {locked}" in beside  # ...but not beside it
    finally:
        locked.chmod(0o755)
        shutil.rmtree(folder)

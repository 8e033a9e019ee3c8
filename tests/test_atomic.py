"""Nothing lost: a write killed (SIGKILL) before, during or after it leaves the complete old
output or the complete new one, never a partial one, and its temporaries are swept by the
next write."""

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from jaxmpc.atomic import atomic_folder, sweep_stale, write_text_atomic

WRITER = textwrap.dedent("""
    import shutil, sys, time
    from pathlib import Path
    from jaxmpc.atomic import atomic_folder, write_atomic

    final, point = Path(sys.argv[1]), sys.argv[2]

    def pause():
        print("ready", flush=True)
        time.sleep(120)

    if point == "before":
        pause()
    if point == "after":  # the new folder swapped in, the old one not yet removed
        shutil.rmtree = lambda *a, **k: pause()
    if point == "file":
        def write(out):
            out.write(b"half")
            out.flush()
            pause()
        write_atomic(final / "a.txt", write)
    with atomic_folder(final) as folder:
        (folder / "a.txt").write_text("new a")
        if point == "during":
            pause()
        (folder / "b.txt").write_text("new b")
    print("done", flush=True)
""")


def contents(folder: Path) -> dict:
    return {p.name: p.read_text() for p in sorted(folder.iterdir())
            if not p.name.startswith(".")}


def temporaries(*folders: Path) -> list[Path]:
    return [p for folder in folders for p in folder.iterdir() if p.name.startswith(".")]


def kill_at(tmp_path, point) -> Path:
    final = tmp_path / "out"
    final.mkdir()
    (final / "a.txt").write_text("old a")
    (final / "b.txt").write_text("old b")
    script = tmp_path / "writer.py"
    script.write_text(WRITER)
    writer = subprocess.Popen([sys.executable, str(script), str(final), point],
                              stdout=subprocess.PIPE, text=True)
    assert writer.stdout.readline().strip() == "ready"
    os.kill(writer.pid, signal.SIGKILL)
    writer.wait(timeout=30)
    return final


OLD = {"a.txt": "old a", "b.txt": "old b"}
NEW = {"a.txt": "new a", "b.txt": "new b"}


@pytest.mark.parametrize("point, left", [("before", OLD), ("during", OLD), ("after", NEW),
                                         ("file", OLD)])
def test_a_write_killed_leaves_the_old_or_the_new_output_whole(tmp_path, point, left):
    final = kill_at(tmp_path, point)
    assert contents(final) == left
    stale = temporaries(tmp_path, final)
    if point == "before":
        assert stale == []
    else:
        assert stale, "the killed writer's temporary"
    # The next write sweeps the dead writer's temporaries, then writes whole.
    write_text_atomic(final / "a.txt", "newer a")
    assert temporaries(final) == [] and contents(final)["a.txt"] == "newer a"
    with atomic_folder(final) as folder:
        (folder / "c.txt").write_text("c")
    assert contents(final) == {"c.txt": "c"}
    assert temporaries(tmp_path, final) == []


def test_a_live_writers_temporary_is_not_swept(tmp_path):
    final = tmp_path / "out"
    with atomic_folder(final) as folder:
        (folder / "x").write_text("x")
        assert sweep_stale(final) == []  # this process is alive: its temporary stays
        assert folder.is_dir()
    assert contents(final) == {"x": "x"}


def test_a_failed_write_removes_its_temporary_and_keeps_the_old_file(tmp_path):
    path = tmp_path / "f.json"
    write_text_atomic(path, "old")
    with pytest.raises(RuntimeError):
        from jaxmpc.persistence import write_atomic

        def broken(out):
            out.write(b"partial")
            raise RuntimeError("disk full")

        write_atomic(path, broken)
    assert path.read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["f.json"]

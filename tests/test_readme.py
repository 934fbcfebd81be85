"""Every code block of the README runs as written, so the user's first page cannot rot.

Python blocks run as scripts, each in a fresh interpreter in an empty folder. Shell blocks run
line by line with this interpreter's environment on PATH, also in an empty folder; two kinds of
line cannot run inside the test suite as written and are checked as far as they can be: `make`
lines (`make test` would run this test again) are dry runs (`make -n`) from the repository root,
and the pip line installs nothing (the test runs it as a dry run without dependencies).
"""
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
BLOCKS = re.findall(r"```(python|sh)\n(.*?)```", (ROOT / "README.md").read_text(), re.S)


def test_the_readme_has_the_blocks_it_promises():
    kinds = [k for k, _ in BLOCKS]
    assert kinds.count("python") >= 4 and kinds.count("sh") >= 3
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 180  # the user's page, not a report


@pytest.mark.parametrize("index", [i for i, (k, _) in enumerate(BLOCKS) if k == "python"])
def test_python_block_runs(index, tmp_path):
    code = BLOCKS[index][1]
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"README python block {index}:\n{code}\n{r.stderr[-3000:]}"


@pytest.mark.parametrize("index", [i for i, (k, _) in enumerate(BLOCKS) if k == "sh"])
def test_shell_block_runs(index, tmp_path):
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    for line in BLOCKS[index][1].splitlines():
        command = line.split("#")[0].strip()
        if not command:
            continue
        cwd = tmp_path
        if command.startswith("make "):
            command, cwd = "make -n " + command[len("make "):], ROOT
        elif command.startswith("pip install"):
            # as a user types it; here a dry run without dependencies, so the test installs nothing
            command, cwd = f"{sys.executable} -m {command} --dry-run --no-deps", ROOT
        r = subprocess.run(["bash", "-c", command], cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, f"README shell line {line!r}:\n{r.stdout[-2000:]}\n{r.stderr[-3000:]}"

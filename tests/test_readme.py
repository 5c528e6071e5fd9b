"""The README's library example runs as written, and its first screen has the two commands."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_library_example_runs(tmp_path, monkeypatch, capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    assert blocks, "README has no python example"
    monkeypatch.chdir(tmp_path)
    exec(compile(blocks[0], "README.md", "exec"), {})
    assert (tmp_path / "cart.npz").exists()
    assert "[ True]" in capsys.readouterr().out


def test_first_screen_gives_two_commands():
    first = README.read_text().split("---")[0]
    commands = re.findall(r"```bash\n(.*?)```", first, flags=re.S)[0].strip().splitlines()
    assert len(commands) == 2
    assert commands[0].startswith("pip install -e . && mpc-koopman demo")
    assert "pytest" in commands[1]

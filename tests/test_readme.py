"""The README's Python example runs and prints what it says."""

import pathlib
import re


def test_readme_python_example_runs(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the atlas example writes atlas.npz
    text = (pathlib.Path(__file__).parent.parent / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks
    for block in blocks:
        exec(compile(block, "README.md", "exec"), {})
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("True stable 0.867")
    assert out[1] == "(56, 400)"
    assert float(out[2]) > 0
    assert out[3] == "rotational (56, 1, 90)"


def test_usermap_doc_example_runs_and_finds_the_published_flip(capsys):
    """docs/usermap.md's example: the Henon flip at a = 3 (1 - b)^2 / 4, as it prints."""
    text = (pathlib.Path(__file__).parent.parent / "docs" / "usermap.md").read_text()
    (block,) = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    exec(compile(block, "docs/usermap.md", "exec"), {})
    out = capsys.readouterr().out.splitlines()
    assert out[:2] == ["stable", "unstable"]
    found, published = (float(v) for v in out[2].split())
    assert abs(found - published) < 1e-12

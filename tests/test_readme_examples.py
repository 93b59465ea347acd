"""The README's Python examples run as written (a documented example that fails is the
worst kind of defect)."""

import pathlib
import re

REPO = pathlib.Path(__file__).resolve().parents[1]


def test_readme_python_examples_run(capsys):
    text = (REPO / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 2, "the README's 'Using it' examples are missing"
    namespace: dict = {}
    exec(compile("\n".join(blocks[:2]), "README.md", "exec"), namespace)
    assert namespace["sig"].accel.shape == (48000,)
    out = capsys.readouterr().out.split("\n")
    assert "(3, 2400, 1)" in out  # the vmapped batch of three fault sizes
    value, grad = (float(x) for x in out[0].split())
    assert value > 0 and grad != 0

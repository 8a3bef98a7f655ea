"""The README's point-cloud example runs as written."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_point_cloud_example_runs(capsys):
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)
    exec(compile(blocks[0], "README.md", "exec"), {})
    n_components, r = capsys.readouterr().out.split()
    assert int(n_components) >= 1 and 0.5 < float(r) <= 1.0

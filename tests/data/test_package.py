"""gripmpc.data stays numpy-only at import; the comparison figure is written."""

import subprocess
import sys

from data_helpers import SAMPLE

from gripmpc.data import SynthConfig, load_handovers, write_synthetic


def test_import_loads_no_heavy_module():
    code = (
        "import sys, gripmpc.data; "
        "print([m for m in ('torch', 'pydrake', 'matplotlib', 'tqdm', 'scipy') if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_synthetic_vs_real_plot_is_a_png(tmp_path):
    from gripmpc.data.plots import plot_synthetic_vs_real

    write_synthetic(tmp_path / "s", SynthConfig(pairs=2, per_set=1, settings=(1,)), progress=False)
    synth = load_handovers(tmp_path / "s").handovers
    out = plot_synthetic_vs_real(load_handovers(SAMPLE).handovers, synth, tmp_path / "fig" / "f.png")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000

"""gripmpc.data stays numpy-only at import; the comparison figure is written."""

import subprocess
import sys

import numpy as np
from data_helpers import SAMPLE

from gripmpc.data import SynthConfig, load_handovers, write_synthetic


def test_import_loads_no_heavy_module():
    code = (
        "import sys, gripmpc.data; "
        "print([m for m in ('torch', 'pydrake', 'matplotlib', 'tqdm', 'scipy') if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def _pixels_near(image: np.ndarray, rgb: tuple[float, float, float], tol: float = 0.05) -> int:
    """Pixels of an (H, W, 3|4) image within ``tol`` of the colour ``rgb`` (0..1) in every channel."""
    return int(np.all(np.abs(image[..., :3] - np.asarray(rgb)) < tol, axis=-1).sum())


def test_synthetic_vs_real_plot_draws_both_kinds_of_handover(tmp_path):
    """The figure is 16 x 7 in at 110 dpi (1760 x 770 px), the real sample is drawn in black and the
    synthetic handovers in colour (the first in tab10 blue #1f77b4 at alpha 0.8): leaving either out removes
    its pixels. Must not pass merely because a PNG was written."""
    import matplotlib.image

    from gripmpc.data.plots import plot_synthetic_vs_real

    write_synthetic(tmp_path / "s", SynthConfig(pairs=2, per_set=1, settings=(1,)), progress=False)
    synth = load_handovers(tmp_path / "s").handovers
    real = load_handovers(SAMPLE).handovers
    images = {}
    for name, r, s in (("both", real, synth), ("real only", real, []), ("synthetic only", [], synth)):
        out = plot_synthetic_vs_real(r, s, tmp_path / "fig" / f"{name}.png")
        images[name] = matplotlib.image.imread(out)
    assert images["both"].shape[:2] == (770, 1760)
    black = (0.0, 0.0, 0.0)
    blue = tuple(0.8 * c + 0.2 for c in (0x1F / 255, 0x77 / 255, 0xB4 / 255))  # drawn at alpha 0.8 on white
    # 8 panels of curves: thousands of curve pixels; axes and text alone leave far fewer
    assert _pixels_near(images["both"], black) > _pixels_near(images["synthetic only"], black) + 5000
    assert _pixels_near(images["both"], blue) > 1000 and _pixels_near(images["real only"], blue) < 50

"""Process settings of every entry point."""
import torch

from nff_vision.cli.main import main
from nff_vision.runtime import configure


def test_configure_flushes_denormal_floats_and_the_cli_applies_it():
    tiny = torch.tensor([1e-40, 1e-30])  # the first is below float32's normal range
    torch.set_flush_denormal(False)
    assert (tiny * 1.0)[0] > 0
    configure()
    assert (tiny * 1.0).tolist() == [0.0, torch.tensor(1e-30).item()]  # normal numbers are untouched
    torch.set_flush_denormal(False)
    main(["bench", "table", "--task", "iphyre", "--only", "none"])  # fails fast, after configuring
    assert (tiny * 1.0)[0] == 0

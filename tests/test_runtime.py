"""Process settings of every entry point."""
import torch

from nff_vision.cli.main import main
from nff_vision.runtime import configure


def test_configure_flushes_denormal_floats_and_the_cli_applies_it():
    torch.set_flush_denormal(False)  # other tests may have run the CLI (which configures) already
    tiny = torch.tensor([1e-40, 1e-30])  # the first is below float32's normal range
    assert (tiny * 1.0)[0] > 0
    configure()
    assert (tiny * 1.0)[0] == 0 and (tiny * 1.0)[1] == tiny[1]  # normal numbers are untouched
    torch.set_flush_denormal(False)
    assert main(["bench", "table", "--task", "iphyre", "--only", "none"]) == 2  # fails fast, after configuring
    assert (tiny * 1.0)[0] == 0

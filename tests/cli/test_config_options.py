"""Plan verbs take their settings as ``--config`` + ``--set plan.KEY=VALUE`` + one flag per field, named as
the field, through the one strict override path; the old flag spellings of recorded commands still work."""
import dataclasses
import json

import pytest

from nff_vision.cli.common import config_option
from nff_vision.cli.main import build_parser, main
from nff_vision.config import ConfigTypeError
from nff_vision.domains.iphyre.plan import PlanConfig as IphyrePlan
from nff_vision.domains.phyre.plan import PlanConfig as PhyrePlan

VERBS = {("phyre", "plan"): PhyrePlan, ("iphyre", "plan"): IphyrePlan}


def parse(*argv):
    return build_parser().parse_args(list(argv))


@pytest.mark.parametrize("verb", VERBS)
def test_every_field_of_the_plan_config_is_a_flag_of_its_name(verb):
    cls = VERBS[verb]
    a = parse(*verb)
    assert config_option(a, cls, "plan") == cls()  # no flag given: the config's own defaults
    for f in dataclasses.fields(cls):
        value = {int: "3", float: "0.5", str: "cross", bool: "false"}[type(f.default)]
        a = parse(*verb, "--" + f.name.replace("_", "-"), value)
        assert getattr(a, f"plan__{f.name}") == value, f.name


def test_config_file_flags_and_set_compose_in_that_order(tmp_path):
    path = tmp_path / "plan.json"
    path.write_text(json.dumps({"touch_window": 4, "spread": 0.0, "candidates": 1000}))
    a = parse("phyre", "plan", "--config", str(path), "--touch-window", "5", "--set", "plan.spread=0.5")
    assert config_option(a, PhyrePlan, "plan") == PhyrePlan(touch_window=5, spread=0.5, candidates=1000)
    old = parse("phyre", "plan", "--touch-tolerance", "2.5")  # the spelling of the plans before 2026-12-22
    assert config_option(old, PhyrePlan, "plan").touch_tolerance_px == 2.5
    assert config_option(parse("iphyre", "plan", "--refine-fp32"), IphyrePlan, "plan") == IphyrePlan(refine_bf16=False)


def test_a_bad_plan_setting_is_named_as_a_plan_field(tmp_path, capsys):
    with pytest.raises(ConfigTypeError, match="plan.touch_window must be an integer, got 1.5"):
        config_option(parse("phyre", "plan", "--touch-window", "1.5"), PhyrePlan, "plan")
    with pytest.raises(KeyError, match="unknown key 'nope'"):
        config_option(parse("phyre", "plan", "--set", "plan.nope=1"), PhyrePlan, "plan")
    assert main(["iphyre", "plan", "--set", "train.epochs=1", "--out", str(tmp_path / "p")]) == 2
    assert "--set train.epochs=1: this verb's settings are plan.KEY=VALUE" in capsys.readouterr().err
    assert main(["phyre", "plan", "--analytic", "best", "--out", str(tmp_path / "p")]) == 2
    assert "analytic='best': choose one of" in capsys.readouterr().err
    assert not (tmp_path / "p").exists()

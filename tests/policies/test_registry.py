"""The policy registry: an unknown option is one clear error listing the valid ones (issue 27,
item 9), for every registered policy."""

import pytest

from visavoid.errors import UnknownOptionError, VisavoidError
from visavoid.policies import is_learned, make_policy, policy_names, policy_options
from visavoid.robot.specs import PioneerConfig


@pytest.mark.parametrize("name", policy_names(), ids=policy_names())
def test_an_unknown_option_names_the_valid_ones(name, tmp_path):
    options = policy_options(name)
    if name == "standstill":  # the one policy with nothing to set says so
        assert options == []
        with pytest.raises(UnknownOptionError, match=r"The standstill policy has no option "
                           r"`x`\. It takes no options\."):  # fmt: skip
            make_policy(name, PioneerConfig(), x=1)
        return
    assert options, f"{name} lists no options"
    typo = options[-1] + "x"
    given = {"model": str(tmp_path / "none")} if is_learned(name) else {}
    with pytest.raises(UnknownOptionError, match=rf"The {name} policy has no option `{typo}`\. "
                       rf"Did you mean: `{options[-1]}`\? Options: .*{options[0]}"):  # fmt: skip
        make_policy(name, PioneerConfig(), **given, **{typo: 1})


def test_the_error_is_a_visavoid_error_and_a_type_error():
    with pytest.raises(VisavoidError) as info:
        make_policy("constant", PioneerConfig(), speed=1)
    assert isinstance(info.value, TypeError)
    assert str(info.value) == "The constant policy has no option `speed`. Options: v_m_s, w_rad_s."

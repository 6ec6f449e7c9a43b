"""The farm refuses, before any worker starts, exactly what a worker's render would refuse:
Blender's size bounds, then tessera.RenderSettings' own rules (no second copy of them)."""
import argparse

import pytest
import tessera

from tessera_farm.job import check_settings

BASE = dict(width=None, height=None, threads=None, aa=None, aa_samples=None)


def args(**given):
    return argparse.Namespace(**dict(BASE, **given))


@pytest.mark.parametrize("given, message", [
    (dict(width=1), "--width 1: below Blender's minimum of 4"),
    (dict(height=70000), "--height 70000: above Blender's maximum of 65536"),
    (dict(threads=-1), "threads -1 must be an integer >= 0"),
    (dict(aa="MSAA", aa_samples=3), "aa_samples 3 must be one of (1, 2, 4, 8, 16) for MSAA"),
    (dict(aa="SSAA", aa_samples=8), "for SSAA"),
    (dict(aa_samples=6), "for MSAA"),          # a count alone means MSAA, as the engine reads it
])
def test_what_a_worker_would_refuse_is_refused_with_render_settings_words(given, message):
    with pytest.raises(ValueError) as raised:
        check_settings(args(**given))
    assert message in str(raised.value)
    assert not str(raised.value).startswith("render settings:")


@pytest.mark.parametrize("given", [dict(), dict(width=4, height=65536), dict(aa="MSAA", aa_samples=16),
                                   dict(aa="SSAA", aa_samples=9), dict(aa="TAA", aa_samples=7), dict(threads=0)])
def test_what_a_worker_renders_passes(given):
    check_settings(args(**given))


def test_the_rules_are_render_settings_own():
    """Each count RenderSettings takes for MSAA passes here, each it refuses is refused."""
    for n in range(1, 20):
        try:
            tessera.RenderSettings(aa="MSAA", aa_samples=n)
            core_takes = True
        except ValueError:
            core_takes = False
        try:
            check_settings(args(aa="MSAA", aa_samples=n))
            farm_takes = True
        except ValueError:
            farm_takes = False
        assert core_takes == farm_takes, n

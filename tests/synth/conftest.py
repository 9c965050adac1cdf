import pytest


@pytest.fixture(scope="session")
def synth_pair(tmp_path_factory):
    """The same small sequence generated twice with the same seed (no sensor noise, so the GT checks are exact)."""
    from showme.synth.generate import SequenceSpec, SynthConfig, generate_dataset

    cfg = SynthConfig(sequences=1, frames=12, width=320, height=180, seed=7, depth_noise=False, motion_blur=False,
                      image_noise_sigma=0.0, specs=[SequenceSpec("can", "textured", "power")])
    a = generate_dataset(tmp_path_factory.mktemp("synth_a"), cfg)[0]
    b = generate_dataset(tmp_path_factory.mktemp("synth_b"), cfg)[0]
    return a, b


@pytest.fixture(scope="session")
def synth_seq(synth_pair):
    return synth_pair[0]

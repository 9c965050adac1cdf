import pytest


@pytest.fixture(scope="session")
def hand_seq(tmp_path_factory):
    """A 640x360 sequence whose hand is well visible (a cube held in a use grasp), 40 frames."""
    from showme.synth.generate import SequenceSpec, SynthConfig, generate_dataset

    cfg = SynthConfig(sequences=1, frames=40, width=640, height=360, seed=11, depth_noise=False,
                      specs=[SequenceSpec("cube", "textured", "use", skin_tone=1, sleeve_color=0)])
    return generate_dataset(tmp_path_factory.mktemp("hand_seq"), cfg)[0]

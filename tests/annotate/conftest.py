import pytest


@pytest.fixture(scope="session")
def rgbd_seq(tmp_path_factory):
    """A 320x180 RGB-D sequence with RealSense-like depth noise (a mug held in a power grasp), 48 frames."""
    from showme.synth.generate import SequenceSpec, SynthConfig, generate_dataset

    cfg = SynthConfig(sequences=1, frames=48, width=320, height=180, seed=5, depth_noise=True, motion_blur=False,
                      specs=[SequenceSpec("025_mug", "textured", "power", skin_tone=1, sleeve_color=2)])
    return generate_dataset(tmp_path_factory.mktemp("rgbd_seq"), cfg)[0]

"""SHOWMe-like synthetic sequences with exact ground truth (``showme synth``).

One subject holds one object rigidly (an anny hand in a grasp fitted to the
object, on a sleeved forearm) and turns it in front of a static camera;
frames are rendered offscreen with pyrender and written in the SHOWMe layout
with every ground truth the toolkit uses.
"""

"""Sequences in the SHOWMe release layout: reading, writing, validating.

The layout: ``docs/data-format.md``.
"""

from showme.data.sequence import Sequence, open_dataset, open_sequence

__all__ = ["Sequence", "open_dataset", "open_sequence"]

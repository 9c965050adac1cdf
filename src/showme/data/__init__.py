"""Sequences in the SHOWMe release layout: reading, writing, validating.

See ``docs/data-format.md`` in the README for the layout.
"""

from showme.data.sequence import Sequence, open_dataset, open_sequence

__all__ = ["Sequence", "open_dataset", "open_sequence"]

"""Stage 2: multi-view reconstruction of the hand-object surface from posed frames and masks."""

"""Local features for ``sfm``: extractors, matchers and the named backends that pair them
(:mod:`.backends`), their caches (:mod:`.run`), and COLMAP's database as the way in (:mod:`.colmap_db`)."""

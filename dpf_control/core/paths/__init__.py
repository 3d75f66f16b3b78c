"""Paths: line and arc segments (:mod:`.geometry`), chains of them with arc length and segment
switching (:mod:`.path`), and their text and YAML form (:mod:`.pathspec`)."""

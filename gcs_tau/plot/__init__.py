"""Figures of a plan, of a flight log folder and of the paper's study: PNG, SVG or HTML, headless matplotlib."""

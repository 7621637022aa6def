"""The paper's experiments as command timelines, with their metrics and plots."""

"""What replay, export and tune hand back: report text and JSON, replayed MCAP files, CSV for R,
the tune search, and progress bars for the long runs."""

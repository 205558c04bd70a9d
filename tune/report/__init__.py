"""What is shown: plain-text and Markdown tables (:mod:`.tables`) and figures (:mod:`.figures`,
:mod:`.trajectory`), drawn with matplotlib's Agg backend and saved atomically."""

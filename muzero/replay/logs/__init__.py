"""The replay store's log tools: listing, frames, stepping, following, diagnosis, export,
and the `muzero replay` command."""

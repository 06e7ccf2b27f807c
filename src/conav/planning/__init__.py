"""Global planners (classical, semantic, VLM), the FMM local policy and stopping at a found target."""

"""The VLM global planner: visual and textual prompts, client, strict reply parsing, cache, call log."""

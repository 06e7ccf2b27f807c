"""The team loop: perception -> team map -> frontiers -> global assignment -> local policy."""

# tests for service

"""Model backends: OpenAI-compatible HTTP and local Hugging Face transformers."""

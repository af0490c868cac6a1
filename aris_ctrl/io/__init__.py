"""Input/output: linear-model export, gain files, the C controller export."""

"""Understanding layer (L2): severity, trends and fusion of the perception outputs."""

"""The application layer: experiments that run the diagnosis and write their reports (above both)."""

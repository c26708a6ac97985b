"""What a run leaves for a person: results folders, figures, animation, report pages."""

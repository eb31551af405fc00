"""What a person looks at: a run's files and figures, the 3-D page, the comparison and sweep reports."""

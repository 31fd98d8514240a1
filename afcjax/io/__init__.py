"""Files and terminals: atomic writes, figures, progress bars."""

"""The paper's experiments: Tables 2-9, pothole scenarios, random terrains, terrain files, reproduce."""

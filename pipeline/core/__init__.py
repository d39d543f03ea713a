"""The foundations every stage stands on: one-line errors, file digests, strict params, profiles and the variant
registry's rules. Nothing here imports the rest of the project, and every stage names this folder as one dep."""

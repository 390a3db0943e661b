"""Result evaluation: ADE and FDE on held-out logs."""

"""Functional Discriminator (contact region vs affordance region) and the planning node."""

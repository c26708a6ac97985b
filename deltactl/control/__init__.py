"""The controllers' Python side: the laws' gains and what the controller senses."""

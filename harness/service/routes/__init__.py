"""One router per resource: campaigns, benches, health, and the web page."""

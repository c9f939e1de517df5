"""The browser viewer: encoding, recorded links, view data, the page in Chromium."""

import matplotlib

matplotlib.use("Agg")  # render_mode="human" must work headless in tests

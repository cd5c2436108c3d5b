"""The flight scorer's single-row path: one live sample scored by one compiled call (`sample_row`, the
loops) over two packed buffers (`row_path`, which packs them and finishes nothing but what Python must).
"""

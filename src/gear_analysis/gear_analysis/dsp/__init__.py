"""Signal processing: order-tracked TSA, band filters, AM/PM demodulation, order spectra."""

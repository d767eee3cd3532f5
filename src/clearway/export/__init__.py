"""Export trained models to edge formats: ONNX float, ONNX int8 (QDQ static), TFLite int8 where possible;
and the float-vs-int8 report (mAP50 / cell and centroid metrics on the validation split)."""

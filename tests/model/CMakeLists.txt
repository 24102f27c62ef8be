vprfilter_add_test(model/model_card_test)
# The shipped cards live in the repository's models/ folder.
target_compile_definitions(model_card_test PRIVATE VPRFILTER_MODELS_DIR="${PROJECT_SOURCE_DIR}/models")
vprfilter_add_test(model/top1_labels_test)
target_compile_definitions(top1_labels_test PRIVATE VPRFILTER_MODELS_DIR="${PROJECT_SOURCE_DIR}/models")
vprfilter_add_test(model/model_identity_test)
# Every card in models/ parses (placeholders for the files a user supplies; no shared data).
vprfilter_add_test(model/shipped_cards_test)
target_compile_definitions(shipped_cards_test PRIVATE VPRFILTER_MODELS_DIR="${PROJECT_SOURCE_DIR}/models")
